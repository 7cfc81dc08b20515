<ParameterList name="FracH2">
  <ParameterList name="Discretisation">
    <Parameter name="Alpha" type="double" value="1.5"/>
  </ParameterList>
</ParameterList>
